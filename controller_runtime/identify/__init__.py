"""`acv identify`: the plant's parameters of eq. (3) from a flight's own log (flight_data), fitted
by equation error then output error through the plant FMU (fit), validated on a held-out part
and written as a scenario that every command takes (report)."""
