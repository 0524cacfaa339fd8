"""The network: namespaces for cuts, the user-space radio joining sites, the sites
themselves, and the PKI and ACL of `--secure`."""
