"""Shipped mission files (installed as `fosmc_missions`); see fosmc_link.experiment.spec."""
