"""Operations: the nightly evaluation and store upkeep."""
