"""Studies: record -> detect -> reconstruct -> evaluate over a grid of objects, arms, plans, seeds and
reconstruction variants, every artefact cached by the inputs that made it, run on Dask (`hapticli study`).

file.py reads and checks the study file, cells.py expands it into tasks and cells with their cache keys,
store.py is the artefact store (a directory or any fsspec URL), stages.py the work one task does,
runner.py runs the tasks on a Dask cluster, tables.py and plots.py write the rows, summary and figures.
"""
