"""Shipped campaign files (installed as `fosmc_campaigns`): experiment/campaign_spec.py."""
