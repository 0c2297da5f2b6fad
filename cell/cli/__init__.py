"""The `hrc-cell` command line: main.py builds the parser from one module
per group of commands (simulation, experiments, figures, realtime);
options.py holds what they share. Command modules parse and print; the
work is done by the packages below."""
