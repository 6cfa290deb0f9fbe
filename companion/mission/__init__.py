"""Missions: YAML schema, conversion to MAVLink mission items and QGC plans, the mission
protocol, and (later) the executor."""
