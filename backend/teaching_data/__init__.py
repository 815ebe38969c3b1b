"""What was taught, as a dataset of its own: a run's episodes (the learner's rollouts and the
demonstrations) and its answered queries, read from a run folder or a service run
(``sources.py``, ``service_run.py``), written as a Hugging Face parquet folder (``hf.py``), a
Minari dataset (``minari_export.py``) or a LeRobot v3.0 dataset (``lerobot.py``), and read back
into a new run (``hf.py: read_hf`` + ``importing.py``). ``records.py`` is the one shape all of
them share; no module here imports the web service or the database.
"""
