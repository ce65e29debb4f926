"""Normative corridors of a lab: imported reference sets and the lab's own corridor from controls."""
