"""RaceLab's application: the race world, the command line, the server, inputs, views and storage."""
