"""phantom_mmac: the PHANToM tracking testbed."""
