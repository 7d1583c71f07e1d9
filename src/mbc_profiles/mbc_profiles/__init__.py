"""mbc_profiles: MBC velocity profiles, the speed-command profile server and the sweep."""
