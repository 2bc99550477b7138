"""The home page and its assets (installed as app.static; see app/resources.py)."""
