"""Reading back and drawing: what the commands wrote, as arrays, tables and figures.

- :mod:`.results` reads a command's output folder back into arrays and DataFrames
  (and names every file the commands write);
- :mod:`.plots` draws those into matplotlib figures;
- :mod:`.table` builds the results table from the run directories.

The notebooks import only this package, so it loads no agent, environment or torch:
a notebook starts in a second or two.
"""
