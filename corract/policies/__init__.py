"""Policies, one folder each; importing this package fills the registry.

Public API: `make_policy(name, config, features, stats, inference)`, `save_policy`, `load_policy`,
`Policy`, `PolicyFeatures`.
"""

from corract.policies.act import model as _act  # noqa: F401  (registers "act")
from corract.policies.base import Policy, PolicyFeatures, make_policy
from corract.policies.corract import model as _corract  # noqa: F401  (registers "corract")
from corract.policies.dp import model as _dp  # noqa: F401  (registers "dp")
from corract.policies.io import load_policy, policy_from_payload, policy_payload, save_policy

__all__ = [
    "Policy",
    "PolicyFeatures",
    "load_policy",
    "make_policy",
    "policy_from_payload",
    "policy_payload",
    "save_policy",
]
