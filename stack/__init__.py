"""The whole system in one command: the deployment config, the table of parts (simulator, companion, shore app),
the launcher that starts, watches and stops them (``python -m stack``, ``make run``) and the flight-controller
parameter check (``python -m stack check-fc``).

Nothing imports this package: it sits above ``sim``, ``autopilot``, ``gcs`` and ``web`` and runs them as processes.
"""
