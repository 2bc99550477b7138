"""formation-designer's app layer: REST API (FastAPI), browser designer (Viser), command line.

Only this package knows about HTTP and browsers; the numbers come from ``quadcore``.
"""
