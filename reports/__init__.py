"""Read-only views of stored results: ``bench report`` (sections driven by each
experiment's ``ReportSpec``), the sweep report, figures, tables and Rerun recordings."""
