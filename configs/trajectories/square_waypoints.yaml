# A 1 m square at 1 m, timed in the CSV file, rest at every corner.
kind: waypoints
file: paths/square.csv    # relative to this file's directory
stop_at_waypoints: true
