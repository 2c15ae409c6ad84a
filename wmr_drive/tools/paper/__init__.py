"""`wmr-drive paper`: rerun the seed paper's experiments in simulation and write the report.

`command` is the CLI (add_arguments, run, reproduce); `runs` the experiments as config overrides;
`published` the paper's published values and verdicts, from the package data `published.yaml`
beside it (loaded through importlib.resources); `report` the Markdown report and `reading` its
"Reading" section. The metrics come from the shared wmr_drive.tools.run_metrics, the figures from
wmr_drive.tools.plot.
"""
