"""Report generation (``bench report``): arrives with F5."""
