"""Headless runs: ``simulate`` (one scenario: trace, summary, plots, recording), the
compiled batch engine behind it, ``compare`` (every solver on every scenario) and
``export-demo`` (a static web demo of one run).
"""
