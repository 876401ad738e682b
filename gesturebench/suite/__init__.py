"""The suite floor: a suite YAML file read with the line of every key (:mod:`.reading`) and
validated into the typed suite model (:mod:`.model`) that the planner walks."""
