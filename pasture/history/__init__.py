"""Historical data: weather files, a grassland growth model, dry matter to sward height."""
