"""Robustness campaigns: many randomized trials of one plan on a faulty emulator.

`draw` turns a campaign file and a seed into emulator faults, `trial` runs one trial,
`runner` runs many (local processes or Ray), `report` scores them.
"""
