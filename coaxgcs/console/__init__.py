"""The console's headless core: engine, card runs, parameter jobs, views; no textual here."""
