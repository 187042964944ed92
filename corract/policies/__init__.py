"""Policies, one folder each; importing this package fills the registry."""
