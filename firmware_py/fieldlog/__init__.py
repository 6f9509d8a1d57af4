"""Field logging: the recorder process beside the controller, the offline summarizer of its
logs, and the ISO 2631-1 ride figures both the summarizer and the plant emulator report.
"""
