# A fleet that knows where its objects are (a simulator, a fake fleet) says
# how far the site's goal is. Real robots publish none: the run then claims
# no success (WIRE.md, "Behind a bridge").
builtin_interfaces/Time stamp
uint16 satisfied  # goal objects in place
uint16 total      # goal objects in all
bool done         # every goal holds
