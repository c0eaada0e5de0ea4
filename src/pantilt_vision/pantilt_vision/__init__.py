"""Camera centroid tracker: threshold, negate, image moments and eq. 5 pointing angles."""
