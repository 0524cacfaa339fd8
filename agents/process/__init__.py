"""The agent processes: router, UAV (its shell and its callbacks), survivor, observer,
recorder, live viewer and the junk flooder; each a thin shell around a pure object."""
