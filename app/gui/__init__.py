"""The browser designer (Viser): one session per browser tab."""
