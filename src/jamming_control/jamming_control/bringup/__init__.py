"""Bring-up: parameter files from the rig description, process supervision for `jamming up`."""
