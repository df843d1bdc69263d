"""surgnav's python side: the client of a running surgnav_node (surgnav.client), beside the generated messages
(surgnav.msg, surgnav.srv)."""
