"""The application: command line, real-time loop, viser GUI."""
