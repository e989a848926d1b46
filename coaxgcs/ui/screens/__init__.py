"""The console's screens: flight, card, parameters, log, and the modal dialogs."""
