"""Thin Gymnasium glue, one module per plant, and the PettingZoo USV env."""
