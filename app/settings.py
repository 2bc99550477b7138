"""Where the servers listen by default: loopback only, unless ``--host`` says otherwise."""

DEFAULT_HOST = "127.0.0.1"
DEFAULT_API_PORT = 8000  # REST API and home page
DEFAULT_GUI_PORT = 8080  # the 3-D designer (viser)
