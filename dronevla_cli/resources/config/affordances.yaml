# What everyday object categories are for: the semantic intent matcher compares a request such as
# "bring me something to drink" or "I need to tighten a screw" with these phrases (and with each
# object's colour, category and synonyms from the world file). Keyed by the world's `category`;
# a category missing here is matched on its name, colour and synonyms alone.
cup: [something to drink from, a drink, water, juice, tea, a beverage, I am thirsty]
mug: [something to drink from, a hot drink, coffee, tea, a beverage, I am thirsty]
bottle: [something to drink, a drink of water, water, a beverage, I am thirsty]
can: [something to drink, a cold drink, soda, cola, a beverage, I am thirsty]
screwdriver: [a tool, tighten a screw, loosen a screw, fix something, repair]
plant: [a green plant in a pot, flowers, decoration]
apple: [something to eat, a snack, food, fruit, I am hungry]
banana: [something to eat, a snack, food, fruit, I am hungry]
book: [something to read, reading, a story, study]
phone: [make a phone call, call someone, send a message, text someone]
bowl: [a dish, serve food, a container for food]
scissors: [cut paper, cut something, a cutting tool]
ball: [something to play with, a toy, play a game, throw and catch, sport]
