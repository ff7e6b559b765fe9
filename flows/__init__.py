"""Prefect flows: DAG wiring, the ``gen2real`` command, deployments and schedules."""
