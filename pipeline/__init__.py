"""nanodrum pipeline: raw AFM files -> calibrated curves -> fits -> reports."""
