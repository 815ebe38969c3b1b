"""The training worker: runs queued runs, plugs the learner into the database, renders clips."""
