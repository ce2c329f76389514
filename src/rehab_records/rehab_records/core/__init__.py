"""ROS-free core of rehab_records: schema, store, session folders, progress, export."""
