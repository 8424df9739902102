"""Configuration: YAML + ``--set`` overrides -> a checked, frozen
:class:`~cluster.config.sections.ExperimentConfig`
(``loader``), the sections (``sections``), the typed builder (``typed``), the algorithms by name
(``registry``), the shipped experiments (``shipped``; the files are in ``cluster/configs/``) and the generated
reference (``reference``)."""
