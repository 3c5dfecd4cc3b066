"""From an implicit function to a watertight mesh: grids, marching cubes/squares, closing, clean-up."""
