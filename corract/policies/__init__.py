"""Policies, one folder each; importing this package fills the registry."""

from corract.policies.act import model as _act  # noqa: F401  (registers "act")
from corract.policies.corract import model as _corract  # noqa: F401  (registers "corract")
from corract.policies.dp import model as _dp  # noqa: F401  (registers "dp")
