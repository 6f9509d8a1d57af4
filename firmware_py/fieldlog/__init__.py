"""Field logging: the recorder process beside the controller (`record`), the offline
summarizer (`summarize`) and MF4 export (`export`) of its logs, what the frames say
(`traffic`: counts, the seat estimate, the per-period summary), the `seat-log` command
(`cli`), and the ISO 2631-1 ride figures (`comfort`) that both the summarizer and the plant
emulator report.
"""
