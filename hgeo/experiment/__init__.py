"""`hgeo experiment`: the paper's tables as config overrides on held-out synthetic data, over seeds.

`protocol` reads a protocol file, `prepare` generates its data, `run` trains and scores one folder
per (row, seed), `stats` gives means, intervals and verdicts, `report` writes the tables and figure,
`check` compares a table with a stored one.
"""
