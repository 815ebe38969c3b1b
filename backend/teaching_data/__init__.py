"""What was taught, as a dataset of its own: a run's episodes (the learner's rollouts and the
demonstrations) and its answered queries, read from a run folder (``sources.py``) or a service
run (``service_run.py``, the one module here that reads the database, through
``storage/feedback.py: teaching_rows``), written as a Hugging Face parquet folder (``hf.py``,
``card.py``), a Minari dataset (``minari_export.py``) or a LeRobot v3.0 dataset (``lerobot.py``),
and read back into a new run (``hf.py: read_hf``, ``upload.py``, ``importing.py``).
``records.py`` is the one shape all of them share; nothing here imports the web service.
"""
