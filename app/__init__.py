"""The application: command line, real-time loop, browser sandbox, headless runs, benchmarks.

Folders: ``loop/`` (the control loop), ``sandbox/`` (the viser GUI), ``headless/``
(simulate, compare, export-demo), ``scenarios/`` (scenario files and programs),
``bench/`` (benchmarks and the soak); :mod:`.cli` dispatches the subcommands and
:mod:`.options` defines the options they share.
"""
