# A downstream project that uses an installed strapcal through find_package.
cmake_minimum_required(VERSION 3.25)
project(strapcal_consumer LANGUAGES CXX)
find_package(strapcal REQUIRED)
add_executable(consumer consumer.cpp)
target_link_libraries(consumer PRIVATE strapcal::strapcal)
