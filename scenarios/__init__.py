"""The thesis scenarios as JSON files (installed as app.scenarios; see app/resources.py)."""
