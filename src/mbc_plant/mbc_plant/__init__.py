"""mbc_plant: servo drive, harmonic drive and reduced-modal composite arm of the MBC rig."""
