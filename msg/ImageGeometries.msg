# Every ultrasound image frame's pixel geometry (latched on ~image_geometry, republished on every change of the
# write path, e.g. a stored ~calibrate_us_probe). The OpenIGTLink bridge folds it into the image edge's TRANSFORM.
surgnav/ImageGeometry[] images
