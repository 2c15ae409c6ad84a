"""The runtime: the loop that drives the core (read -> step -> write), its runners, the command
queue, loop statistics, realtime scheduling, sd_notify and process setup."""
