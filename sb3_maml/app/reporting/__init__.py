"""A run's and a study's reports: tables, figures and the statistics over seeds, beside the paper's numbers."""
