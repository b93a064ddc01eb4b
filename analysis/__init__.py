"""Analysis of run directories: tables and seaborn figures (see ``python -m analysis.report``)."""
